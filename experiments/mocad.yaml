# MoCAD (Macao; urban, left-hand traffic; not public) in the STDAN/HLTP .mat layout, 10 Hz,
# NGSIM windows at 5 Hz. Lengths on disk are taken as metres (scale 1.0); use 0.3048 for feet.
seed_everything: 42
trainer:
  max_epochs: 20
  gradient_clip_val: 1.0
  default_root_dir: outputs/mocad
  log_every_n_steps: 20
  logger:
    - class_path: lightning.pytorch.loggers.CSVLogger
      init_args: {save_dir: outputs/mocad, name: csv}
    - class_path: lightning.pytorch.loggers.TensorBoardLogger
      init_args: {save_dir: outputs/mocad, name: tensorboard}
    - class_path: lightning.pytorch.loggers.WandbLogger
      init_args: {save_dir: outputs/mocad, project: safecast, offline: true}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: outputs/mocad/checkpoints
        monitor: val/rmse_avg
        mode: min
        filename: "best-{epoch:02d}"
    # last.ckpt = the state after the latest finished epoch, written every epoch (the resume
    # point of --ckpt_path last); the checkpoint above keeps the best epoch only.
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: outputs/mocad/checkpoints
        filename: last
        save_top_k: 1
        enable_version_counter: false
    - class_path: lightning.pytorch.callbacks.LearningRateMonitor
      init_args: {logging_interval: step}
    - class_path: lightning.pytorch.callbacks.RichProgressBar
model:
  model:
    variant: full
    t_f: 25
    rss: {mu: 2.5}   # urban margin (paper); accelerations are estimated from the data
  lr: 0.001
  pretrain_epochs: 2
  rate_hz: 5.0
data:
  class_path: safecast.data.mocad.MoCADDataModule
  init_args:
    # TrainSet.mat / ValSet.mat / TestSet.mat from the authors; replace with where they live.
    paths: [/path/to/MoCAD]
    scale: 1.0
    batch_size: 128
    seed: 42

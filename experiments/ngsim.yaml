# NGSIM US-101 / I-80 (10 Hz, feet on disk, metres inside), CS-LSTM windows at 5 Hz.
seed_everything: 42
trainer:
  max_epochs: 20
  gradient_clip_val: 1.0
  default_root_dir: outputs/ngsim
  log_every_n_steps: 20
  logger:
    - class_path: lightning.pytorch.loggers.CSVLogger
      init_args: {save_dir: outputs/ngsim, name: csv}
    - class_path: lightning.pytorch.loggers.TensorBoardLogger
      init_args: {save_dir: outputs/ngsim, name: tensorboard}
    - class_path: lightning.pytorch.loggers.WandbLogger
      init_args: {save_dir: outputs/ngsim, project: safecast, offline: true}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: outputs/ngsim/checkpoints
        monitor: val/rmse_avg
        mode: min
        filename: "best-{epoch:02d}"
    # last.ckpt = the state after the latest finished epoch, written every epoch (the resume
    # point of --ckpt_path last); the checkpoint above keeps the best epoch only.
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: outputs/ngsim/checkpoints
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
  lr: 0.001
  pretrain_epochs: 2
  rate_hz: 5.0
data:
  class_path: safecast.data.NGSIMDataModule
  init_args:
    # Raw trajectories-*.txt, CSV exports or CS-LSTM TrainSet/ValSet/TestSet.mat files
    # (directories or globs); replace with where your copy of NGSIM lives.
    paths: [/path/to/NGSIM/data]
    batch_size: 128
    seed: 42
    window:
      hist_len: 16
      fut_len: 25
      step: 2
      stride: 1   # every frame is a sample time, as CS-LSTM

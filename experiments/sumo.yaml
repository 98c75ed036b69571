# The built-in default: SUMO "congested" (US-101-like) recordings in NGSIM raw format, read by
# the NGSIM reader. Full-length training profile; `experiments/quick.yaml` shortens it.
seed_everything: 42
trainer:
  max_epochs: 20
  gradient_clip_val: 1.0
  default_root_dir: outputs/sumo
  log_every_n_steps: 20
  logger:
    - class_path: lightning.pytorch.loggers.CSVLogger
      init_args: {save_dir: outputs/sumo, name: csv}
    - class_path: lightning.pytorch.loggers.TensorBoardLogger
      init_args: {save_dir: outputs/sumo, name: tensorboard}
    - class_path: lightning.pytorch.loggers.WandbLogger
      init_args: {save_dir: outputs/sumo, project: safecast, offline: true}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: outputs/sumo/checkpoints
        monitor: val/rmse_avg
        mode: min
        filename: "best-{epoch:02d}"
    # last.ckpt = the state after the latest finished epoch, written every epoch (the resume
    # point of --ckpt_path last); the checkpoint above keeps the best epoch only.
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: outputs/sumo/checkpoints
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
  class_path: safecast.data.SUMODataModule
  init_args:
    scenario: congested
    seeds: [1, 2, 3]
    duration_s: 900.0
    batch_size: 128
    seed: 42
    window:
      hist_len: 16
      fut_len: 25
      step: 2
      stride: 5

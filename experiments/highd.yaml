# highD (25 Hz, metres): XX_tracks.csv with XX_tracksMeta.csv and XX_recordingMeta.csv beside it.
# With no `window`, windows are derived from each recording's frameRate: 5 Hz steps
# (step = frameRate / 5 frames), 16 history and 25 future points, one sample per vehicle and step.
# Split: by vehicle id, 70/10/20, per recording and driving direction.
seed_everything: 42
trainer:
  max_epochs: 20
  gradient_clip_val: 1.0
  default_root_dir: outputs/highd
  log_every_n_steps: 20
  logger:
    - class_path: lightning.pytorch.loggers.CSVLogger
      init_args: {save_dir: outputs/highd, name: csv}
    - class_path: lightning.pytorch.loggers.TensorBoardLogger
      init_args: {save_dir: outputs/highd, name: tensorboard}
    - class_path: lightning.pytorch.loggers.WandbLogger
      init_args: {save_dir: outputs/highd, project: safecast, offline: true}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: outputs/highd/checkpoints
        monitor: val/rmse_avg
        mode: min
        filename: "best-{epoch:02d}"
    # last.ckpt = the state after the latest finished epoch, written every epoch (the resume
    # point of --ckpt_path last); the checkpoint above keeps the best epoch only.
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: outputs/highd/checkpoints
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
  class_path: safecast.data.highd.HighDDataModule
  init_args:
    # Folder of the highD release's data/ (or globs of XX_tracks.csv); replace with your copy.
    paths: [/path/to/highD/data]
    batch_size: 128
    seed: 42

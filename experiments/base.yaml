# What every experiment shares: seed, trainer, loggers and callbacks. A dataset config includes
# it (`config: base.yaml`) and holds only what differs, setting single trainer options by their
# dotted names (`trainer.max_epochs: 30`: a `trainer:` block there would replace this whole
# one). The paths below follow trainer.default_root_dir (omegaconf interpolation, resolved after
# every config and command-line option is merged: `--trainer.default_root_dir X` moves them all).
seed_everything: 42
# The validation metric the best checkpoint is selected by (val/wsade on ApolloScape), and
# whether smaller is better (`monitor: epoch` with `monitor_mode: max` selects the last epoch).
monitor: val/rmse_avg
monitor_mode: min
trainer:
  max_epochs: 20
  gradient_clip_val: 1.0
  default_root_dir: outputs/default
  log_every_n_steps: 20
  logger:
    - class_path: lightning.pytorch.loggers.CSVLogger
      init_args: {save_dir: "${trainer.default_root_dir}", name: csv}
    - class_path: lightning.pytorch.loggers.TensorBoardLogger
      init_args: {save_dir: "${trainer.default_root_dir}", name: tensorboard}
    - class_path: lightning.pytorch.loggers.WandbLogger
      init_args: {save_dir: "${trainer.default_root_dir}", project: safecast, offline: true}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: "${trainer.default_root_dir}/checkpoints"
        monitor: "${monitor}"
        mode: "${monitor_mode}"
        filename: "best-{epoch:02d}"
    # last.ckpt = the state after the latest finished epoch, written every epoch (the resume
    # point of --ckpt_path last); the checkpoint above keeps the best epoch only.
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: "${trainer.default_root_dir}/checkpoints"
        filename: last
        save_top_k: 1
        enable_version_counter: false
    - class_path: lightning.pytorch.callbacks.LearningRateMonitor
      init_args: {logging_interval: step}
    - class_path: lightning.pytorch.callbacks.RichProgressBar

# What every experiment shares; a dataset config includes it and sets trainer and model options
# by dotted names (a `trainer:` or `model:` block would replace this one). See docs/usage.md,
# "Configs".
seed_everything: 42
# The metric the best checkpoint is selected by (`monitor: epoch`, `max`: the last epoch).
monitor: val/rmse_avg
monitor_mode: min
# The LightningModule's parts (docs/design.md, "The LightningModule"): the network (its t_f and
# dt are linked from the data), Adam at the paper's 1e-3 (left unfused: fused where it can be),
# cosine warm restarts every 5 epochs, stepped per epoch.
model:
  net:
    class_path: safecast.models.safecast.SafeCast
  optimizer:
    class_path: torch.optim.Adam
    init_args: {lr: 0.001}
  scheduler:
    class_path: torch.optim.lr_scheduler.CosineAnnealingWarmRestarts
    init_args: {T_0: 5}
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
    # last.ckpt: every epoch, the resume point of --ckpt_path last
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: "${trainer.default_root_dir}/checkpoints"
        filename: last
        save_top_k: 1
        enable_version_counter: false
    - class_path: safecast.training.callbacks.GUFNoiseLog   # σ of the GUF noise per epoch
    - class_path: lightning.pytorch.callbacks.LearningRateMonitor
      init_args: {logging_interval: step}
    - class_path: lightning.pytorch.callbacks.RichProgressBar

# Sim-to-real: fine-tune a SUMO checkpoint on real NGSIM US-101 recordings (the shared ones by
# default), split by vehicle 70/10/20; the test split is vehicles the model never saw.
# `make run` runs it after the SUMO job: --model.init_checkpoint outputs/sumo/best.ckpt.
# The model section must match the checkpoint's network (experiments/sumo.yaml's).
seed_everything: 42
trainer:
  max_epochs: 20
  gradient_clip_val: 1.0
  default_root_dir: outputs/sim2real
  log_every_n_steps: 5
  logger:
    - class_path: lightning.pytorch.loggers.CSVLogger
      init_args: {save_dir: outputs/sim2real, name: csv}
    - class_path: lightning.pytorch.loggers.TensorBoardLogger
      init_args: {save_dir: outputs/sim2real, name: tensorboard}
  callbacks:
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: outputs/sim2real/checkpoints
        monitor: val/rmse_avg
        mode: min
        filename: "best-{epoch:02d}"
    - class_path: lightning.pytorch.callbacks.ModelCheckpoint
      init_args:
        dirpath: outputs/sim2real/checkpoints
        filename: last
        save_top_k: 1
        enable_version_counter: false
    - class_path: lightning.pytorch.callbacks.RichProgressBar
model:
  model:
    variant: full
    t_f: 25
  lr: 0.001
  pretrain_epochs: 0
  restart_epochs: 20
  rate_hz: 5.0
data:
  class_path: safecast.data.NGSIMDataModule
  init_args:
    paths: [../shared/data/ngsim_us101]
    batch_size: 64
    seed: 42
    window:
      hist_len: 16
      fut_len: 25
      step: 2
      stride: 1

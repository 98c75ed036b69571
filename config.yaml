# lightning.pytorch==2.6.6
seed_everything: 42
trainer:
  accelerator: auto
  strategy: auto
  devices: auto
  num_nodes: 1
  precision: null
  logger: false
  callbacks:
  - class_path: safecast.prediction.PredictionWriter
    init_args:
      output_dir: /tmp/pytest-of-root/pytest-12/popen-gw0/test_predict_keeps_same_named_0/pred
      apolloscape: false
      overwrite: true
  fast_dev_run: false
  max_epochs: null
  min_epochs: null
  max_steps: -1
  min_steps: null
  max_time: null
  limit_train_batches: null
  limit_val_batches: null
  limit_test_batches: null
  limit_predict_batches: null
  overfit_batches: 0.0
  val_check_interval: null
  check_val_every_n_epoch: 1
  num_sanity_val_steps: null
  log_every_n_steps: null
  enable_checkpointing: null
  enable_progress_bar: null
  enable_model_summary: null
  accumulate_grad_batches: 1
  gradient_clip_val: null
  gradient_clip_algorithm: null
  deterministic: null
  benchmark: null
  inference_mode: true
  use_distributed_sampler: true
  profiler: null
  detect_anomaly: false
  barebones: false
  plugins: null
  sync_batchnorm: false
  reload_dataloaders_every_n_epochs: 0
  default_root_dir: null
  enable_autolog_hparams: true
  model_registry: null
model:
  model: null
  network: safecast
  cslstm: null
  lr: 0.001
  pretrain_epochs: 1
  maneuver_weight: 1.0
  mse_weight: 0.0
  restart_epochs: 5
  rate_hz: 5.0
  horizons_s:
  - 1.0
  - 2.0
  - 3.0
  - 4.0
  - 5.0
  estimate_rss: true
  per_type_metrics: false
  nonfinite_loss: raise
  init_checkpoint: null
  type_weights: null
  mirror_prob: 0.0
  point_forecast: mode
  ema_decay: null
  swa_cycles: null
  test_time_mirror: false
  ensemble_members: []
data:
  class_path: safecast.data.NGSIMDataModule
  init_args:
    paths:
    - /tmp/pytest-of-root/pytest-12/popen-gw0/test_predict_keeps_same_named_0/a/rec.txt
    - /tmp/pytest-of-root/pytest-12/popen-gw0/test_predict_keeps_same_named_0/b/rec.txt
    window: null
    batch_size: 128
    num_workers: 0
    seed: 42
    split_fractions:
    - 0.7
    - 0.1
    - 0.2
    max_samples: null
    cache_dir: /tmp/pytest-of-root/pytest-12/popen-gw0/test_predict_keeps_same_named_0/cache
    folds: null
    fold: 0
    val_fraction: 0.1
    fold_by: recording
    bucket_by_agents: false
monitor: val/rmse_avg
monitor_mode: min
untrained: true
overwrite: false
optimizer: null
lr_scheduler: null
return_predictions: null
ckpt_path: null
weights_only: null

# ApolloScape trajectory (2 Hz, metres, urban Beijing): 6 observed + 6 future points, targets of
# types 1-4 in their heading frame, neighbours within radius_m. Split: by file, 70/10/20.
config: base.yaml
monitor: val/wsade
trainer.default_root_dir: outputs/apolloscape
# 6 cosine cycles of 5 epochs: 5-fold CV WSADE 0.971, -4.3 % against 12 epochs (5/5 folds) and
# -12.4 % against the 4-epoch ablation budget, the best checkpoint still in the last cycle (docs/experiments/apolloscape.md).
trainer.max_epochs: 30
model:
  model:
    variant: full
    t_f: 6
    rss: {mu: 2.5}   # urban margin (paper); accelerations are estimated from the data
  lr: 0.001
  pretrain_epochs: 2
  rate_hz: 2.0
  evaluation:
    horizons_s: [1.0, 2.0, 3.0]
    per_type_metrics: true
    point_forecast: mixture_mean   # 5-fold WSADE -2.0 % (docs/experiments/apolloscape.md)
    test_time_mirror: true         # 5-fold WSADE -1.25 %, 5/5 folds (docs/experiments/apolloscape.md)
data:
  class_path: safecast.data.apolloscape.ApolloScapeDataModule
  init_args:
    # Relative to the repository root: the 40 training files shared beside the checkout.
    paths: [../shared/data/apolloscape/prediction_train]
    radius_m: 30.0
    lat_threshold_m: 1.0
    min_speed_m_s: 0.5
    heading_min_disp_m: 0.5
    # test: 20 % of the files; validation: 1/8 of the vehicles of every other file (not whole
    # files: a handful of files made checkpoint selection a coin toss).
    val_split: vehicles
    # Also train on windows whose target is missing at some history/future points (masked);
    # validation and test keep full windows. 5-fold CV: WSADE -3.7 %, better in 5/5 folds.
    train_targets: partial
    # Batches of similar agent counts: 4x faster training steps here; measured by the same
    # 5-fold CV with no accuracy change on ApolloScape (WSADE 1.174; 1.172 without, measured on
    # the previous release's code).
    bucket_by_agents: true
    batch_size: 128
    seed: 42

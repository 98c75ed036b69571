# ApolloScape trajectory (2 Hz, urban): 6 observed + 6 future points, types 1-4; split by file
# 70/10/20. Every choice below is measured in docs/experiments/apolloscape.md.
config: base.yaml
monitor: val/wsade
trainer.default_root_dir: outputs/apolloscape
trainer.max_epochs: 30   # 6 cosine cycles of 5 epochs
model.rss: {mu: 2.5}   # urban margin (paper); accelerations are estimated from the data
model.pretrain_epochs: 2
model.evaluation:
  horizons_s: [1.0, 2.0, 3.0]
  per_type_metrics: true
  point_forecast: mixture_mean
  test_time_mirror: true
data:
  class_path: safecast.data.apolloscape.ApolloScapeDataModule
  init_args:
    paths: [../shared/data/apolloscape/prediction_train]   # relative to the repository root
    radius_m: 30.0
    lat_threshold_m: 1.0
    min_speed_m_s: 0.5
    heading_min_disp_m: 0.5
    val_split: vehicles   # 1/8 of the vehicles of every training file
    train_targets: partial   # also windows with a partly missing target (masked)
    bucket_by_agents: true   # batches of similar agent counts
    batch_size: 128
    seed: 42

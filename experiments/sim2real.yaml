# Sim-to-real: fine-tune a SUMO checkpoint on real NGSIM US-101 recordings (the shared ones by
# default), split 70/10/20 by scenario group (data.groups): the test split is scenes and
# vehicles the model never saw (docs/experiments/sim2real.md).
# `make run` runs it after the SUMO job: --model.init_checkpoint outputs/sumo/best.ckpt.
# The model section must match the checkpoint's network (experiments/sumo.yaml's).
config: base.yaml
# The fine-tuned model is the last epoch's (the end of its one cosine cycle), not the best on
# validation: about 90 validation windows made that choice noise. Re-testing the 5-fold
# by-vehicle cross-validation's last epochs instead of their best: RMSE AVG 2.882 -> 2.778,
# 1 s 0.617 -> 0.596 (docs/experiments/sim2real.md).
monitor: epoch
monitor_mode: max
trainer.default_root_dir: outputs/sim2real
trainer.log_every_n_steps: 5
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
    groups: ../shared/data/ngsim_us101/meta/scenario_groups.csv
    batch_size: 64
    seed: 42
    window:
      hist_len: 16
      fut_len: 25
      step: 2
      stride: 1

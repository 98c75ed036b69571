# Sim-to-real: fine-tune a SUMO checkpoint (--model.init_checkpoint) on real NGSIM US-101, split
# by scenario group; the model section must match the checkpoint's. docs/experiments/sim2real.md
config: base.yaml
monitor: epoch        # the last epoch, not the best on validation
monitor_mode: max
trainer.default_root_dir: outputs/sim2real
trainer.log_every_n_steps: 5
model.pretrain_epochs: 0
model.scheduler:   # one cosine cycle over the budget
  class_path: torch.optim.lr_scheduler.CosineAnnealingWarmRestarts
  init_args: {T_0: 20}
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

# The built-in default: SUMO "congested" (US-101-like) recordings in NGSIM raw format, read by
# the NGSIM reader. Full-length training profile; `experiments/quick.yaml` shortens it.
config: base.yaml
trainer.default_root_dir: outputs/sumo
model.pretrain_epochs: 2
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

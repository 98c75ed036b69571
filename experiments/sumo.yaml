# The built-in default: SUMO "us101" recordings (calibrated to real US-101 tracks; "congested"
# is the default until 0.5, `--data.init_args.scenario congested`) in NGSIM raw format, read by
# the NGSIM reader. Full-length training profile; `experiments/quick.yaml` shortens it.
config: base.yaml
trainer.default_root_dir: outputs/sumo
model.pretrain_epochs: 2
data:
  class_path: safecast.data.SUMODataModule
  init_args:
    scenario: us101   # its own seeds and duration (6 x 7.5 min; congested: 3 x 15 min)
    batch_size: 128
    seed: 42
    window:
      hist_len: 16
      fut_len: 25
      step: 2
      stride: 5

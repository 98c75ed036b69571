# MoCAD (Macao; urban, left-hand traffic; not public) in the STDAN/HLTP .mat layout, 10 Hz,
# NGSIM windows at 5 Hz. Lengths on disk are taken as metres (scale 1.0); use 0.3048 for feet.
config: base.yaml
trainer.default_root_dir: outputs/mocad
model.rss: {mu: 2.5}   # urban margin (paper); accelerations are estimated from the data
model.pretrain_epochs: 2
data:
  class_path: safecast.data.mocad.MoCADDataModule
  init_args:
    # TrainSet.mat / ValSet.mat / TestSet.mat from the authors; replace with where they live.
    paths: [/path/to/MoCAD]
    scale: 1.0
    batch_size: 128
    seed: 42

# highD (25 Hz, metres): XX_tracks.csv with XX_tracksMeta.csv and XX_recordingMeta.csv beside it.
# With no `window`, windows are derived from each recording's frameRate: 5 Hz steps
# (step = frameRate / 5 frames), 16 history and 25 future points, one sample per vehicle and step.
# Split: by vehicle id, 70/10/20, per recording and driving direction.
config: base.yaml
trainer.default_root_dir: outputs/highd
model.pretrain_epochs: 2
data:
  class_path: safecast.data.highd.HighDDataModule
  init_args:
    # Folder of the highD release's data/ (or globs of XX_tracks.csv); replace with your copy.
    paths: [/path/to/highD/data]
    batch_size: 128
    seed: 42

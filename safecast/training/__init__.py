"""Training: the LightningModule, losses, callbacks, run fingerprints, the prediction writer
and the Lightning CLI."""

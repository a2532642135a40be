"""The LightningModule (``task``) and callbacks."""

"""BEV models: ``model(image, K, T_bev_cam) -> BEV logits (B, C, Hb, Wb)``, and baselines."""

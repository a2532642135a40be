# @package _global_
# Issue 38's recipe screening: the plain recipe of conf/train.yaml (AdamW 2e-3, 10 % warm-up,
# cosine to 0, no clipping, raw weights), named beside the variants so a sweep's
# categorical over `+recipe` holds it; its runs are the same runs as without `+recipe`.
{}

# Extra Lightning callbacks, each a named _target_ block; bevlab's own (last.ckpt, SIGTERM,
# step timer, visualiser, learning curve, progress bar) are always there. Several at once:
# callbacks=[lr_monitor,...].

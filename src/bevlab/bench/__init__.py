"""Benchmarks: ``python -m bevlab.bench [--device cpu|cuda] [--out bench/results.json]``
(``make bench``). Modules: ``timing`` (medians, memory, the machine's load), ``kernels``
(world, renderer, lifting, scaling), ``steps`` (the training step and its options),
``utilisation`` (the step against this machine's peaks, scheduling), ``models`` (every
model's latency and memory), ``report`` (the tables, each figure's target as data).

Each figure is the median of repeated runs after warm-up; ratios are measured in the same
run (these machines are noisy). Figures so far:
    * world: full frames per second (RGB, depth, PV semantics, pseudolabels, predicted
      depth, BEV ground truth and mask) at 192x96 px and a 64x64 BEV, one thread;
    * depth renderer vs a bare ``grid_sample`` of as many points and channels as it
      samples (its valid pixels; throughput ratio, forward + backward), and vs one of
      every target pixel (what a dense renderer samples);
    * Simple-BEV lifting vs a bare 4-D ``grid_sample`` on precomputed coordinates;
    * every model of ``conf/model``: parameters, inference latency at batch 1 and peak
      memory at the ``quick`` sizes (synthetic nuScenes-like world, CPU widths) and the
      ``full`` sizes (nuScenes as in the thesis: 896x448 px, 200x196 BEV, the papers'
      backbones and widths), each in a fresh process so that peaks do not mix.
    * the training step of the default job (RendBEV, quick profile) split into data wait,
      forward, render+loss and backward+optimiser; dataloader samples/s from the on-disk
      cache; peak resident memory of a short default ``bevlab-train`` in its own process;
    * scaling of render+loss (forward + backward) with target frames (1, 3, 8) and image
      size (1x, 4x pixels), and of volumetric rendering with samples per ray (16, 32, 64):
      each as the cost per unit of work at the largest setting over the smallest (1.0 is
      linear; fixed overheads make it smaller);
    * a RendBEV training step with volumetric rendering through a density field (m = 32,
      64) against the depth-based step (KITTI-360-like world): time ratio and memory;
    * the default job's training step (loss terms compiled) with them eager, under bf16
      autocast and with the network compiled too, against the default fp32 step
      (``loss.compile``, ``trainer.precision`` and ``model.compile`` options);
    * the training step and render+loss with glibc's default allocator (a fresh process)
      against this run's, which keeps freed memory for reuse as training does by default
      (``trainer.keep_freed_memory``, ``bevlab.allocator``; ``--allocator glibc`` runs
      every figure with glibc's default);
    * this machine's peaks (matmul and 3x3 convolution in fp32 and bf16, copy bandwidth)
      and the default training step's FLOPs, seconds and utilisation of them by phase
      (forward, backward, optimiser) in fp32, bf16 autocast and channels-last memory
      (``--only utilisation`` runs these and the next figure alone);
    * scheduling: one run on all threads against two runs side by side on half each.
A busy machine (1-minute load above a quarter of the cores before the run) is reported
in the results and on the console: its figures are not comparable.
"""

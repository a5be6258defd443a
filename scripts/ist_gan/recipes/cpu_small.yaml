# CPU recipe (issue 18): the Incremental Spatial Transformer generator at a
# width that trains within 40 minutes on 2 cores, with the 3-scale
# discriminator and feature matching. No pretrained VGG16 exists here, so the
# perceptual term is off and a masked L1 + image-gradient loss on the label's
# coverage takes its place (uncovered cells weigh 0; docs/generator.md,
# "CPU recipe"). Keys are train.py options (dashes or underscores); flags
# given on the command line override them.
#   python3 scripts/ist_gan/train.py --recipe scripts/ist_gan/recipes/cpu_small.yaml \
#       --dataset DATASET --out runs/cpu
# scripts/train_cpu.sh builds the data (bipm synth, several seeds) and runs
# the whole chain.

# Generator: two downsamplings (the 128x64 BEV keeps a 32x16 bottleneck of
# ngf * 2^2 = 64 channels; four left 8x4), 6 STRes blocks, 0.56 M parameters;
# the image skip starts the output at the one-step warp of the front image
# (docs/generator.md, "CPU recipe": measured 35 min run).
ngf: 16
n_downsample: 2
image_skip: true
n_blocks: 6
loc_channels: 16
# Discriminators: 3 scales of a 3-layer PatchGAN, feature matching over 4 layers.
ndf: 32
num_d: 3
d_layers: 3
d_condition: none
fm_layers: 4
lambda_fm: 5.0
# Losses without pretrained weights: masked L1 + gradient. L1 150 rather than
# 50 or 10 keeps the adversarial terms from trading PSNR for edges (+0.08 dB
# far, -0.014 recall); the in-house perceptual network (train_cpu.sh --percep)
# and no pixel term were measured too (docs/generator.md, "Which loss").
lambda_vgg: 0.0
lambda_l1: 150.0
lambda_grad: 10.0
# Optimisation: Adam as pix2pixHD; the epochs are few, the last ones decay.
# scripts/train_cpu.sh's data: 768 training pairs (24 drives), so 5 epochs =
# 3840 iterations, about 600 s alone on the 2 cores (0.16 s each, 320x240
# front -> 128x64 BEV). The same iterations over 6 drives (20 epochs)
# memorise them: -0.13 dB in the far band.
batch_size: 1
lr: 0.0002
beta1: 0.5
beta2: 0.999
epochs: 5
decay_epochs: 3
# Time budget: stop (and checkpoint) after 40 minutes of training, whichever
# comes first; --resume continues the clock.
max_minutes: 40
# 2 cores: both for torch, data decoded once in the main process.
threads: 2
workers: 0
cache_data: true
device: cpu
# Curves: validation after every epoch on a held-out split of its own.
val_split: val
val_max: 16
val_every: 1
save_every: 1
seed: 0

"""Training: the UD-VAE (stage 1), the generator on the frozen VAE's tokens (stage 2), or both.

    reactor train vae --data DIR/xsub.train.h5 --out runs/nano --size nano
    reactor train generator --data DIR/xsub.train.h5 --out runs/nano
    reactor train all --data DIR/xsub.train.h5 --out runs/nano --size nano
    torchrun --standalone --nproc_per_node 4 -m controller.cli train all --data ... --out ...
    torchrun --nnodes 2 --nproc_per_node 8 --rdzv_backend c10d --rdzv_endpoint HOST:29500 \\
        -m controller.cli train all --data ... --out ...

Under torchrun, DistributedDataParallel is picked up from the environment (gloo on CPU,
NCCL on GPU); rank 0 alone logs and saves. Runs resume exactly with --resume.
"""

# Lightning DDP over GPUs and nodes (gloo on CPU, nccl on GPU); sync BN across processes.
# CPU check: python train.py trainer=ddp trainer.accelerator=cpu trainer.devices=2 trainer.sync_batchnorm=false
# (SyncBatchNorm needs GPUs)
# Cluster: trainer.num_nodes=N with a SLURM launcher (see docs/detector.md).
defaults:
  - default
strategy: ddp
accelerator: auto
devices: 2
num_nodes: 1
sync_batchnorm: true
use_distributed_sampler: true

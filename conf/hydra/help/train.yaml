# `windowcount train --help` (and `python train.py --help` in a checkout): only the keys train uses.
app_name: windowcount train
header: |
  windowcount train: train the window detector (Lightning); checkpoints and TensorBoard logs in the run folder
footer: |
  Any key can be overridden with key=value (Hydra); --cfg job prints the whole composed config,
  --hydra-help Hydra's own options.
template: |
  ${hydra.help.header}
  Usage: windowcount train [key=value ...]

  Keys:
    experiment=NAME            a whole recipe: drone_fpn, source_fpn, combined_fpn, source, combined, paper_source, paper_source_finish, paper_combined, paper_cmp, smoke
    data=NAME                  dataset: cmp, spb, yolo, coco, zju, iiith, combined, rectified, real, synthetic
    model=NAME                 network + codec + loss + schedule (conf/model/)
    trainer=default|cpu|gpu|ddp Lightning trainer (cpu: bf16-mixed; trainer.precision=auto: bf16 where the hardware has it natively); trainer.max_epochs=N ...
    logger=tensorboard|csv|none logging
    init_from=PATH             fine-tune: start from a checkpoint's weights
    ckpt_path=PATH             resume a run exactly from a Lightning .ckpt
    datamodule.batch_size=8    batch size (datamodule.* : loaders and augmentation)
    seed=42                    random seed
    output_dir=DIR             run folder (default outputs/train/<date>_<time>)
    -m ... / hparams_search=optuna sweeps (multirun/<task>/...)

  Examples:
    windowcount train experiment=smoke
    windowcount train -m model.backbone.width=0.5,1.0 trainer.max_epochs=5

  ${hydra.help.footer}

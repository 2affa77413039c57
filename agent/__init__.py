"""DriveCoT-Agent: configs (config), backbones (backbones), the network (model, heads), losses,
the decision through the expert's `decide` (decision), the static-video augmentation (augment),
training (train, checkpoint, data) and the open-loop metrics of the paper's Table 2 (metrics,
eval_open). See ../shared/DESIGN.md."""

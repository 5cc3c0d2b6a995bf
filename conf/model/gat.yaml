# Fig. 4 network with graph-attention layers (schema: marl_atc.models.ModelConfig).  The GAT is
# the schema's default network (widths [64, 128], head 64, 4 heads, slope 0.2), so nothing is
# restated here; `python train/train.py --cfg job` shows the composed values.

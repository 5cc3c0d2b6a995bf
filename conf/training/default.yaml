# A2C with GAE, docs/model.md §7: the paper's settings.  Every default lives in the schema,
# marl_atc.training.config.TrainingConfig (the one source of truth), so this file sets nothing;
# the other files of this group state only what they change from it.  Show the composed values with
#   python train/train.py training=default --cfg job

# TorchRL CSVLogger: <run_dir>/<exp_name>/scalars/<metric>.csv, rows "update,value".
backend: csv
exp_name: train
progress_bar: true

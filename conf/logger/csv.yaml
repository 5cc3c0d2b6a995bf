# TorchRL CSVLogger: <run_dir>/<exp_name>/scalars/<metric>.csv, rows "update,value".
# The schema's default logger (LoggerConfig), so nothing is restated here.

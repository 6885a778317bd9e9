# No MLflow: metrics go nowhere (checkpoints and the console summary remain).
enabled: false
tracking_uri: null
experiment_name: evdepth
run_name: null
log_checkpoints: false
http: null

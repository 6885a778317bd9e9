# MLflow (evdepth.tracking): null tracking_uri = MLFLOW_TRACKING_URI or the project-local sqlite store.
enabled: true
tracking_uri: null
experiment_name: evdepth
run_name: null          # null: <schedule>-<dataset>-<backend>
log_checkpoints: true   # upload the final checkpoint as an artifact
# An HTTP tracking server that stops answering must not stall training: MLflow's own retries (its defaults:
# 7 retries with exponential backoff, 120 s per request) are bounded here, set before any client is made,
# and a failed call leaves the store alone for retry_after_s (metrics buffered, other records dropped, with
# warnings). null leaves MLflow's setting (or its MLFLOW_HTTP_REQUEST_* environment variable) as it is.
http:
  max_retries: 2        # MLFLOW_HTTP_REQUEST_MAX_RETRIES, 0..10
  timeout_s: 5          # MLFLOW_HTTP_REQUEST_TIMEOUT, seconds per request (integer)
  backoff_factor: 1     # MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR, seconds doubled per retry (integer, 0..120)
  backoff_jitter: 0.5   # MLFLOW_HTTP_REQUEST_BACKOFF_JITTER, seconds
  retry_after_s: 120    # after a failed call, seconds before the store is tried again
  max_buffered: 10000   # metric points kept meanwhile (the oldest beyond are dropped)

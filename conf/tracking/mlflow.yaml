# MLflow tracking: a local sqlite store by default; any MLflow URI works (http://host:5000, ...).
uri: sqlite:///mlflow.db
enabled: true

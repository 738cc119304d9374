# Prometheus for `docker compose --profile monitoring up`: scrapes the API's /metrics.
global:
  scrape_interval: 15s
scrape_configs:
  - job_name: recon
    metrics_path: /metrics
    static_configs:
      - targets: ["api:8000"]

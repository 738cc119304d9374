# One Redis (append-only, never evicting a job), the API, several workers, one shared artifact
# volume. More workers: docker compose up --scale worker=8. Workers on other hosts need only
# REDIS_URL and the artifact store mounted at the same path (RECON_DATA_DIR).
# Validate with: docker compose config
services:
  redis:
    image: redis:7
    command:
      - redis-server
      - --appendonly
      - "yes"
      - --appendfsync
      - everysec
      - --maxmemory-policy
      - noeviction
      - --save
      - ""
    volumes: ["redis-data:/data"]
    restart: unless-stopped
  api:
    build: .
    command: ["uvicorn", "--factory", "service.app:create_app", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      REDIS_URL: redis://redis:6379/0
      RECON_DATA_DIR: /data
      # RECON_API_KEYS_FILE: /data/api-keys   (recon keys add NAME --file /data/api-keys)
      # RECON_RATE_LIMIT_PER_MINUTE: "600"
    ports: ["8000:8000"]
    volumes: ["artifacts:/data"]
    depends_on: [redis]
    restart: unless-stopped
  worker:
    build: .
    command: ["recon", "worker", "--device", "cpu"]
    environment:
      REDIS_URL: redis://redis:6379/0
      RECON_DATA_DIR: /data
      RECON_WORKER_MAX_JOBS: "200"
      RECON_WORKER_MAX_MEMORY_MB: "16000"
    volumes: ["artifacts:/data"]
    depends_on: [redis]
    restart: unless-stopped  # a recycled or crashed worker comes back
    deploy:
      replicas: 4
  prometheus:  # docker compose --profile monitoring up
    image: prom/prometheus:v3.5.0
    profiles: ["monitoring"]
    command: ["--config.file=/etc/prometheus/prometheus.yml"]
    volumes: ["./deploy/prometheus.yml:/etc/prometheus/prometheus.yml:ro"]
    ports: ["9090:9090"]
    depends_on: [api]
volumes:
  redis-data:
  artifacts:

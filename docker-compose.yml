# One Redis (append-only), the API, N workers, one shared artifact volume.
# Scale workers with: docker compose up --scale worker=4
services:
  redis:
    image: redis:7
    command: ["redis-server", "--appendonly", "yes", "--save", ""]
    volumes: ["redis-data:/data"]
  api:
    build: .
    command: ["uvicorn", "--factory", "service.app:create_app", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      REDIS_URL: redis://redis:6379/0
    ports: ["8000:8000"]
    volumes: ["artifacts:/data"]
    depends_on: [redis]
  worker:
    build: .
    command: ["recon", "worker"]
    environment:
      REDIS_URL: redis://redis:6379/0
    volumes: ["artifacts:/data"]
    depends_on: [redis]
volumes:
  redis-data:
  artifacts:

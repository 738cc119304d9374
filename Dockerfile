FROM python:3.11-slim
RUN apt-get update && apt-get install -y --no-install-recommends make && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY . /app
RUN pip install --no-cache-dir -c constraints.txt .
ENV RECON_DATA_DIR=/data RECON_JAX_CACHE_DIR=/data/jax-cache

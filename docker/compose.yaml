# dropperlife with its passages on a Dask cluster: a scheduler, two workers and the service, all
# from the same image (the workers import the project's code from it: nothing to ship to them).
#
#   docker build -t dropperlife .
#   docker compose -f docker/compose.yaml up -d        # or docker-compose (v1) with the same file
#   curl -s http://127.0.0.1:8000/ready                # "dask": {"ok": true, "workers": 2}
#
# Scale the workers with `--scale worker=N` (docker-compose v1 ignores deploy.replicas); give each worker 1 thread (the passages are
# CPU-bound processes' work) and about 0.3 GiB (0.8 GiB on 40-span lines: docs/deploy.md). The scheduler is
# reachable only inside the compose network. scripts/compose-smoke.sh runs a study through it and
# checks it equals the local pool's.
services:
  scheduler:
    image: ${DROPPERLIFE_IMAGE:-dropperlife}
    entrypoint: ["python", "-m", "distributed.cli.dask_scheduler", "--port", "8786", "--dashboard-address", ":0"]
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 8786), 2)"]
      interval: 5s
      retries: 20
  worker:
    image: ${DROPPERLIFE_IMAGE:-dropperlife}
    entrypoint: ["python", "-m", "distributed.cli.dask_worker", "tcp://scheduler:8786",
                 "--nworkers", "1", "--nthreads", "1", "--memory-limit", "2GiB", "--no-dashboard"]
    environment:
      OMP_NUM_THREADS: "1"
      OPENBLAS_NUM_THREADS: "1"
    depends_on: [scheduler]
    deploy:
      replicas: 2
  service:
    image: ${DROPPERLIFE_IMAGE:-dropperlife}
    environment:
      DROPPERLIFE_DASK_SCHEDULER: tcp://scheduler:8786
      DROPPERLIFE_DASK_TIMEOUT_S: "30"
    ports: ["127.0.0.1:${DROPPERLIFE_PORT:-8000}:8000"]
    volumes: ["dropperlife-data:/data"]
    depends_on: [scheduler, worker]
volumes:
  dropperlife-data:

# The explorer as a container: `docker build -t pairflow .` then
# `docker run -p 5006:5006 -e PAIRFLOW_ORIGIN=localhost:5006 pairflow`.
# Python matches requires-python in pyproject.toml.
FROM python:3.11-slim

# Numba needs a writable cache, and os.cpu_count() sees the host's CPUs, not the container's share.
# PAIRFLOW_ORIGIN: the host:port the browser uses to reach the server (Bokeh refuses other
# websocket origins).
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NUMBA_CACHE_DIR=/tmp/numba \
    NUMBA_NUM_THREADS=1 \
    OPENBLAS_NUM_THREADS=1 \
    OMP_NUM_THREADS=1 \
    PAIRFLOW_ORIGIN=localhost:5006

WORKDIR /src
COPY pyproject.toml README.md ./
COPY src ./src
COPY solver ./solver
COPY app ./app
COPY static ./static
RUN pip install . && rm -rf /src

# A numeric uid, so that the host (and Kubernetes' runAsNonRoot) can tell it is not root.
RUN useradd --create-home --uid 1000 pairflow
USER 1000
WORKDIR /home/pairflow

# Build the channel kernel's table (~/.cache/pairflow) and Numba's cache (a step and a
# streamline field of the explorer) now, not in the first visitor's session.
RUN python -c "from pairflow.solver.greens import channel_green; channel_green([0.0, 0.0], [1.0, 0.5], 2.0)" \
 && python -c "from pairflow.app.explorer.worker import warm_up; warm_up()"

EXPOSE 5006

# Slim images have no curl: ask the server's /liveness endpoint with Python's urllib.
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import urllib.request, sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:5006/liveness', timeout=4).status != 200)"]

# A shell so that $PAIRFLOW_ORIGIN is expanded; exec so that the server gets the stop signals.
# The cap on simulations running at once defaults to os.cpu_count(), which in a container is the
# host's count: override with `docker run ... pairflow pairflow serve ... --max-running 2`.
CMD ["sh", "-c", "exec pairflow serve --address 0.0.0.0 --port 5006 --allow-websocket-origin \"$PAIRFLOW_ORIGIN\""]

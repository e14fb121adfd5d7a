# The SITL stack in one image: the plant (python -m simulator), the flight controller
# (python -m firmware_py) and the ground-station CLI (python -m gcs / quad-gcs).
# docker-compose.yml runs one service per process from this image.
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLBACKEND=Agg

WORKDIR /app
COPY . /app
RUN pip install . && useradd --create-home --uid 1000 quad
USER quad
WORKDIR /home/quad

CMD ["quadsitl", "--help"]

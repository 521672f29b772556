# usvcosim: one image for every service; the command picks the service (see compose/docker-compose.yml).
FROM python:3.11-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends gcc libc6-dev iproute2 \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /opt/usvcosim
COPY pyproject.toml README.md ./
COPY usvcosim ./usvcosim
COPY contracts ./contracts
COPY services ./services
COPY fmus ./fmus
COPY scenarios ./scenarios
# the plant FMUs are compiled from source in the image, never copied in as binaries
RUN pip install --no-cache-dir . && usvcosim build-fmus
ENV USVCOSIM_LISTEN_HOST=0.0.0.0 \
    PYTHONUNBUFFERED=1
ENTRYPOINT ["usvcosim"]
CMD ["--help"]

FROM debian:bookworm
COPY scripts/setup.sh /opt/femxdem/scripts/setup.sh
RUN /opt/femxdem/scripts/setup.sh \
    && apt-get install -y -qq --no-install-recommends python-is-python3 \
    && rm -rf /var/lib/apt/lists/*
COPY . /opt/femxdem
WORKDIR /opt/femxdem
ENV PYTHONPATH=/opt/femxdem OMP_NUM_THREADS=1 OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
VOLUME /work/out
CMD ["python", "demos/biaxial.py", "--out", "/work/out", "--overwrite"]

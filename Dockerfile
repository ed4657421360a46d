FROM debian:bookworm
COPY scripts/setup.sh /opt/femxdem/scripts/setup.sh
RUN /opt/femxdem/scripts/setup.sh \
    && apt-get install -y -qq --no-install-recommends python-is-python3 \
    && rm -rf /var/lib/apt/lists/*
COPY . /opt/femxdem
WORKDIR /opt/femxdem
# HOME in /tmp: the JIT, matplotlib and RVE caches must be writable also under `docker run -u UID:GID`
# (output files owned by the user), where the user has no home folder
ENV PYTHONPATH=/opt/femxdem OMP_NUM_THREADS=1 OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
    HOME=/tmp/home
VOLUME /work/out
CMD ["python", "demos/biaxial.py", "--out", "/work/out", "--overwrite"]

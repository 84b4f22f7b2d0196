# The image of deploy/k8s (and of `reasonable serve` anywhere): the release binary, with the
# scenarios, stakeholder files, sweeps and deploy scripts it is run on, under /opt/reasonable.
#
#   docker build -t reasonable:0.1.0 .
#   docker run --rm reasonable:0.1.0 run                 # the paper's experiment
#   docker run --rm -p 8080:8080 reasonable:0.1.0 serve --addr 0.0.0.0:8080 --token-file ...
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked --bin reasonable

FROM debian:bookworm-slim
COPY --from=build /src/target/release/reasonable /usr/local/bin/reasonable
WORKDIR /opt/reasonable
COPY scenarios scenarios
COPY stakeholders stakeholders
COPY sweeps sweeps
COPY deploy deploy
ENTRYPOINT ["reasonable"]

# The RSP demo as services: rsp-server, a simulated Player robot, the Player bridge streaming it
# into a session, a watcher, and rsp-eval scoring the run (as scripts/demo.sh does on one host).
#   docker compose -f docker/compose.yaml up --build      (or podman-compose)
# What a user changes is here at the top: the published port, the session and robot, and the
# config folder mounted over the image's /etc/rsp (session configs: textproto or JSON).
# Everything talks TLS with bearer tokens: the `certs` service makes a test CA, certificates,
# tokens and principals.json on the `tls` volume (once; replace them with your own there).
x-settings:
  server-port: &server-port "127.0.0.1:50051:50051"  # host:port published for outside clients
  session: &session demo
  scenario: &scenario case-study-one  # the simulated robot, and what eval scores against
  configs: &configs ../configs:/etc/rsp:ro
  tls: &tls tls:/etc/rsp-tls

x-rsp: &rsp
  image: rsp-runtime:latest
  build: {context: .., dockerfile: docker/Dockerfile, target: runtime}
  volumes: [*configs, *tls]

services:
  certs:
    <<: *rsp
    entrypoint: ["rsp-make-certs"]
    command: ["/etc/rsp-tls", "server"]  # "server": the name clients here reach it by.

  server:
    <<: *rsp
    # Sessions are kept on the `sessions` volume: a restarted server gets them back.
    command: ["--listen", "0.0.0.0:50051", "--watcher-queue", "100000",
              "--data-dir", "/var/lib/rsp", "--fsync", "batch",
              "--tls-cert", "/etc/rsp-tls/server.pem", "--tls-key", "/etc/rsp-tls/server.key",
              "--tls-client-ca", "/etc/rsp-tls/ca.pem",
              "--principals", "/etc/rsp-tls/principals.json"]
    ports: [*server-port]
    volumes: [*configs, *tls, "sessions:/var/lib/rsp"]
    depends_on:
      certs: {condition: service_completed_successfully}

  robot:
    <<: *rsp
    entrypoint: ["rsp-player-sim"]
    command: ["--listen", "0.0.0.0:6665", "--scenario", *scenario, "--seed", "1", "--speed", "1"]

  # Creates the session, watches it and scores the run once the robot's data is all applied.
  # It and the bridge are the principal "writer" (they own the session); rsp-watch "watcher".
  eval:
    <<: *rsp
    entrypoint: ["rsp-eval"]
    command: ["--server", "server:50051", "--session-id", *session, "--external-robot",
              "--scenario", *scenario, "--seed", "1", "--keep-session",
              "--tls-ca", "/etc/rsp-tls/ca.pem", "--token-file", "/etc/rsp-tls/writer.token"]
    depends_on:
      server: {condition: service_healthy}

  bridge:
    <<: *rsp
    entrypoint: ["rsp-player-bridge"]
    command: ["--server", "server:50051", "--session", *session, "--attach",
              "--player", "robot:6665", "--player-reconnect-s", "30",
              "--tls-ca", "/etc/rsp-tls/ca.pem", "--token-file", "/etc/rsp-tls/writer.token"]
    restart: on-failure  # Until eval has created the session (NOT_FOUND before that).
    depends_on:
      server: {condition: service_healthy}
      robot: {condition: service_started}
      eval: {condition: service_started}

  watcher:
    <<: *rsp
    entrypoint: ["rsp-watch"]
    command: ["--server", "server:50051", "--session", *session, "--wait-seconds", "60",
              "--pose-rate", "2",
              "--tls-ca", "/etc/rsp-tls/ca.pem", "--token-file", "/etc/rsp-tls/watcher.token"]
    depends_on:
      server: {condition: service_healthy}

volumes:
  sessions: {}
  tls: {}

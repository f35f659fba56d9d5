# Run servopath beside other containers (a vision stack, a robot cell controller):
#   docker compose -f deploy/compose.yaml up --build
services:
  servopath:
    build:
      context: ..
      dockerfile: Dockerfile
    image: servopath:0.1.0
    ports:
      - "8080:8080"
    environment:
      SERVOPATH_BIND: "0.0.0.0:8080"
      SERVOPATH_LOG_FORMAT: json
      # SERVOPATH_AUTH_TOKEN: change-me
    read_only: true
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true
    user: "10001:10001"
    restart: unless-stopped
    healthcheck:
      test: ["CMD", "/usr/local/bin/servopath", "healthcheck"]
      interval: 10s
      timeout: 3s
      retries: 3
    stop_grace_period: 40s

# Scrapes the rockcut server's /metrics. The server binds 0.0.0.0 in compose,
# so auth is on: create a token (docker compose exec rockcut rockcut-server
# token create --name prometheus) and put it below.
scrape_configs:
  - job_name: rockcut
    scrape_interval: 5s
    authorization:
      credentials: REPLACE_WITH_A_TOKEN
    static_configs:
      - targets: ["rockcut:8080"]

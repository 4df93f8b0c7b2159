#!/usr/bin/env bash
# Installs what the browser test of the person page needs, on a fresh Debian
# machine as root: Debian's Chromium (the test drives /usr/bin/chromium; no
# browser is downloaded) and the pinned npm packages (playwright-core, ws).
set -euo pipefail
cd "$(dirname "$0")"
if [ ! -x /usr/bin/chromium ]; then
    if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
        echo "== installing chromium (apt-get)"
        apt-get update -qq
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
    else
        echo "browser/setup.sh: Debian's chromium is needed (apt-get install chromium)" >&2
        exit 1
    fi
fi
if ! command -v node >/dev/null 2>&1; then
    echo "browser/setup.sh: Node.js is needed (apt-get install nodejs npm)" >&2
    exit 1
fi
if [ ! -d node_modules/playwright-core ] || [ ! -d node_modules/ws ]; then
    echo "== npm ci (playwright-core, ws)"
    npm ci --no-audit --no-fund --loglevel=error
fi

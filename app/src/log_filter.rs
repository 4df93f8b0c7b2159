//! Which log lines the binaries print: `RUST_LOG` read as a list of
//! `target=level` directives (`info`, `srx_controller=debug,foxglove=warn`),
//! with the binary's default when it is unset.
//!
//! `tracing_subscriber`'s [`Targets`] filter parses these without a regex
//! engine (the `env-filter` feature would compile one into every binary for
//! span and field filters nobody here uses). A `RUST_LOG` that is not such a
//! list is not ignored in silence: [`from_env`] says so in one line and keeps
//! the default.

use tracing_subscriber::filter::Targets;

/// The filter `RUST_LOG` names, or `default` (itself a directive list the
/// binary ships, e.g. `"info,foxglove=warn"`) when it is unset or empty.
/// An unparsable `RUST_LOG` prints one line on stderr and keeps `default`.
pub fn from_env(default: &str) -> Targets {
    let value = std::env::var("RUST_LOG").ok();
    match parse(value.as_deref(), default) {
        Ok(t) => t,
        Err(why) => {
            eprintln!("{why}");
            default.parse().unwrap_or_default()
        }
    }
}

/// [`from_env`]'s rule on a given value: `Err` is the line it prints.
pub fn parse(rust_log: Option<&str>, default: &str) -> Result<Targets, String> {
    match rust_log.map(str::trim) {
        None | Some("") => default
            .parse()
            .map_err(|e| format!("log filter {default:?}: {e} (a bug: the built-in default must parse)")),
        Some(v) => v.parse().map_err(|e| {
            format!(
                "RUST_LOG={v:?} is not a list of target=level directives ({e}); \
                 logging with the default {default:?} (e.g. RUST_LOG=info or RUST_LOG=srx_controller=debug)"
            )
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracing::Level;
    use tracing_subscriber::filter::LevelFilter;

    #[test]
    fn unset_or_empty_rust_log_keeps_the_default() {
        for v in [None, Some(""), Some("  ")] {
            let t = parse(v, "info,foxglove=warn").unwrap();
            assert!(t.would_enable("srx_controller", &Level::INFO));
            assert!(!t.would_enable("foxglove::ws", &Level::INFO));
            assert!(t.would_enable("foxglove::ws", &Level::WARN));
        }
    }

    #[test]
    fn a_target_directive_raises_one_crate_only() {
        let t = parse(Some("warn,srx_controller=debug"), "info").unwrap();
        assert!(t.would_enable("srx_controller::cycle", &Level::DEBUG));
        assert!(!t.would_enable("srx_sim_ecu", &Level::INFO));
        assert_eq!(
            parse(Some("off"), "info").unwrap().default_level(),
            Some(LevelFilter::OFF)
        );
    }

    #[test]
    fn a_bad_rust_log_is_named_with_the_default_kept() {
        let why = parse(Some("srx_controller=loud"), "info").unwrap_err();
        assert!(
            why.starts_with("RUST_LOG=\"srx_controller=loud\" is not a list"),
            "{why}"
        );
        assert!(why.contains("logging with the default \"info\""), "{why}");
        assert!(!why.contains('\n'), "{why}");
    }
}

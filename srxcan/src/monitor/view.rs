//! Drawing a [`Table`] with ratatui: two status lines, the table, a key line.
//! Any area works, down to zero cells (what does not fit is cut off).

use super::model::{EcuState, Table};
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Cell, Paragraph, Row, Table as TableWidget};

/// What the screen says about the input besides the table.
pub struct Status<'a> {
    /// The log's name or the bus address.
    pub source: &'a str,
    /// `live`, `playing at 1x`, `end of log`, ...
    pub state: &'a str,
    /// The last problem worth showing (a bus error frame, a bad log line), if any.
    pub note: Option<&'a str>,
}

fn opt(v: Option<f64>, prec: usize) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.prec$}"))
}

/// The first status line: source, state, frame count.
pub fn head_line(t: &Table, s: &Status<'_>) -> String {
    let mut l = format!("srxcan monitor  {}  [{}]  {} frames", s.source, s.state, t.frames);
    if t.error_frames > 0 {
        l.push_str(&format!(", {} error frames", t.error_frames));
    }
    l
}

/// The second status line: the ECU's state and the bus load.
pub fn ecu_line(t: &Table) -> String {
    let ecu = match &t.ecu {
        EcuState::NotInDbc => "ECU: - (no EcuStatus.State in the DBC)".to_owned(),
        EcuState::NotSeen => "ECU: no EcuStatus yet".to_owned(),
        EcuState::Seen { state, fault: Some(f) } => format!("ECU: {state} (fault {f})"),
        EcuState::Seen { state, fault: None } => format!("ECU: {state}"),
    };
    // Short enough for 80 columns with a long ECU state; the bit rate is
    // one word ("1 Mbit/s"), so a narrower terminal cuts whole words of it
    // rather than digits of a number.
    format!(
        "{ecu}   bus load {} % last s, {:.1} % mean, {}",
        opt(t.load_percent, 1),
        t.mean_load_percent,
        bit_rate(t.bitrate)
    )
}

/// `1 Mbit/s`, `500 kbit/s`, `83333 bit/s`.
fn bit_rate(b: u32) -> String {
    if b >= 1_000_000 && b % 1_000_000 == 0 {
        format!("{} Mbit/s", b / 1_000_000)
    } else if b >= 1000 && b % 1000 == 0 {
        format!("{} kbit/s", b / 1000)
    } else {
        format!("{b} bit/s")
    }
}

/// Draws the whole screen.
pub fn draw(f: &mut Frame<'_>, t: &Table, s: &Status<'_>) {
    let [head, body, keys] =
        Layout::vertical([Constraint::Length(2), Constraint::Min(0), Constraint::Length(1)]).areas(f.area());
    let bold = Style::default().add_modifier(Modifier::BOLD);
    f.render_widget(
        Paragraph::new(vec![Line::from(head_line(t, s)).style(bold), Line::from(ecu_line(t))]),
        head,
    );
    let header = Row::new(
        [
            "id",
            "name",
            "count",
            "rate/Hz",
            "period/ms",
            "jit99/us",
            "e2e",
            "age/s",
            "signals",
        ]
        .into_iter()
        .map(Cell::from),
    )
    .style(Style::default().add_modifier(Modifier::REVERSED));
    let rows = t.rows.iter().map(|r| {
        let id = if r.extended {
            format!("{:08X}", r.id)
        } else {
            format!("{:03X}", r.id)
        };
        let e2e = r.e2e_errors.map_or_else(|| "-".into(), |n| n.to_string());
        let style = if r.e2e_errors.unwrap_or(0) > 0 {
            Style::default().add_modifier(Modifier::BOLD)
        } else {
            Style::default()
        };
        Row::new(vec![
            Cell::from(id),
            Cell::from(r.name.clone()),
            Cell::from(r.count.to_string()),
            // A message sent on events has a count and an age, no rate.
            Cell::from(if r.event_driven {
                "event".to_owned()
            } else {
                format!("{:.1}", r.rate_hz)
            }),
            Cell::from(if r.event_driven {
                "-".into()
            } else {
                opt(r.period_ms, 3)
            }),
            Cell::from(if r.event_driven {
                "-".into()
            } else {
                opt(r.jitter_p99_us, 0)
            }),
            Cell::from(e2e),
            Cell::from(format!("{:.2}", r.age_s)),
            Cell::from(r.signals.clone()),
        ])
        .style(style)
    });
    let name_w = t.rows.iter().map(|r| r.name.len()).max().unwrap_or(4).clamp(4, 20) as u16;
    let id_w = if t.rows.iter().any(|r| r.extended) { 8 } else { 3 };
    let widths = [
        Constraint::Length(id_w),
        Constraint::Length(name_w),
        Constraint::Length(9),
        Constraint::Length(8),
        Constraint::Length(9),
        Constraint::Length(8),
        Constraint::Length(5),
        Constraint::Length(7),
        Constraint::Min(8),
    ];
    f.render_widget(TableWidget::new(rows, widths).header(header), body);
    let mut k = "q: quit".to_owned();
    if let Some(n) = s.note {
        k.push_str("   ");
        k.push_str(n);
    }
    f.render_widget(Paragraph::new(k), keys);
}

#[cfg(test)]
mod tests {
    use super::super::model::Model;
    use super::*;
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    use srx_driver::dbc::Database;
    use srx_driver::frame::Timestamp;
    use srx_driver::messages::*;

    fn table() -> Table {
        let db = Database::parse(srx_driver::SRX4CH_DBC).unwrap();
        let mut m = Model::new(&db, None).unwrap();
        for k in 0..20u64 {
            let f = TorqueCmd::new(TorqueCmdEnable::On, 1.5, -0.25)
                .unwrap()
                .sealed(k)
                .to_frame();
            m.add(Timestamp(1_000_000_000 + k * 1_000_000), &f);
        }
        m.table(Timestamp(1_020_000_000))
    }

    fn screen(w: u16, h: u16) -> String {
        let mut term = Terminal::new(TestBackend::new(w, h)).unwrap();
        let t = table();
        let s = Status {
            source: "gen.log",
            state: "end of log",
            note: None,
        };
        term.draw(|f| draw(f, &t, &s)).unwrap();
        let buf = term.backend().buffer().clone();
        let mut out = String::new();
        for y in 0..buf.area.height {
            for x in 0..buf.area.width {
                out.push_str(buf[(x, y)].symbol());
            }
            out.push('\n');
        }
        out
    }

    #[test]
    fn the_screen_has_the_status_the_header_and_a_row_per_message() {
        let s = screen(120, 10);
        assert!(s.contains("srxcan monitor  gen.log  [end of log]  20 frames"), "{s}");
        assert!(s.contains("ECU: no EcuStatus yet"), "{s}");
        assert!(s.contains("rate/Hz") && s.contains("signals"), "{s}");
        let row = s.lines().find(|l| l.contains("TorqueCmd")).unwrap();
        assert!(row.starts_with("044"), "{row}");
        assert!(row.contains("1000.0") && row.contains("Tau1: 1.5 N.m"), "{row}");
        assert!(s.contains("q: quit"), "{s}");
    }

    #[test]
    fn at_80_columns_the_status_lines_end_in_whole_words() {
        let s = screen(80, 10);
        let ecu = s.lines().nth(1).unwrap();
        assert!(ecu.trim_end().ends_with("1 Mbit/s"), "{ecu}");
    }

    #[test]
    fn an_event_driven_message_shows_its_count_and_age_not_a_rate() {
        let db = Database::parse(srx_driver::SRX4CH_DBC).unwrap();
        let mut m = Model::new(&db, None).unwrap();
        // An Enable, then a Disable 15 s later: two events, not a 0.1 Hz message.
        let cmd = |c, k: u64| {
            ControllerCmd::new(c, k as f64, ControllerCmdAckFault::None)
                .unwrap()
                .sealed(k)
                .to_frame()
        };
        m.add(Timestamp(1_000_000_000), &cmd(ControllerCmdCommand::Enable, 0));
        m.add(Timestamp(1_002_000_000), &cmd(ControllerCmdCommand::None, 1));
        m.add(Timestamp(16_000_000_000), &cmd(ControllerCmdCommand::Disable, 2));
        let t = m.table(Timestamp(17_000_000_000));
        assert!(t.rows[0].event_driven);
        let mut term = Terminal::new(TestBackend::new(120, 6)).unwrap();
        let st = Status {
            source: "x.log",
            state: "end of log",
            note: None,
        };
        term.draw(|f| draw(f, &t, &st)).unwrap();
        let buf = term.backend().buffer().clone();
        let row: String = (0..buf.area.width).map(|x| buf[(x, 3)].symbol().to_string()).collect();
        assert!(row.contains("ControllerCmd") && row.contains("event"), "{row}");
        assert!(
            !row.contains("Hz") && !row.contains("0.1 ") && !row.contains("14997"),
            "{row}"
        );
        assert!(row.contains("1.00"), "age 1 s: {row}");
        // A cyclic one keeps its rate.
        assert!(!table().rows[0].event_driven);
    }

    #[test]
    fn a_tiny_terminal_draws_without_panicking() {
        for (w, h) in [(0, 0), (1, 1), (5, 2), (20, 3), (3, 40)] {
            let s = screen(w, h);
            assert_eq!(s.lines().count(), h as usize);
        }
    }
}

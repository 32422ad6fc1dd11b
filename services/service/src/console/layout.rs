//! The frame every page shares: the head (stylesheet, script, CSRF token), the navigation, who is
//! signed in, and small pieces the pages repeat (times, states, problems).

use super::SignedIn;
use crate::auth::Scope;
use maud::{DOCTYPE, Markup, html};

/// The pages, in the navigation's order: path and label.
pub const NAV: [(&str, &str); 8] = [
    ("/", "Instruments and queue"),
    ("/scans", "Scans"),
    ("/samples", "Samples"),
    ("/plans", "Plans"),
    ("/models", "Models"),
    ("/files", "Files"),
    ("/viewer", "Viewer"),
    ("/certificates", "Certificates"),
];

/// A whole page: `active` is the navigation entry it belongs to.
pub fn page(title: &str, who: &SignedIn, active: &str, body: Markup) -> Markup {
    html! {
        (DOCTYPE)
        html lang="en" {
            head {
                meta charset="utf-8";
                meta name="viewport" content="width=device-width, initial-scale=1";
                meta name="csrf-token" content=(who.csrf);
                title { (title) " · gonio" }
                link rel="stylesheet" href="/console/console.css";
                script src="/console/console.js" defer {}
            }
            body {
                a.skip href="#main" { "Skip to the page" }
                header.top {
                    span.brand { "gonio" }
                    nav aria-label="Pages" {
                        ul {
                            @for (href, label) in NAV {
                                li {
                                    @if href == active {
                                        a href=(href) aria-current="page" { (label) }
                                    } @else {
                                        a href=(href) { (label) }
                                    }
                                }
                            }
                        }
                    }
                    form.who method="post" action="/sign-out" {
                        span {
                            (who.principal.name) " ("
                            (scopes(who))
                            ")"
                        }
                        input type="hidden" name="csrf" value=(who.csrf);
                        button type="submit" { "Sign out" }
                    }
                }
                main id="main" tabindex="-1" {
                    h1 { (title) }
                    p.problem role="alert" hidden {}
                    (body)
                }
            }
        }
    }
}

fn scopes(who: &SignedIn) -> String {
    who.principal
        .scopes
        .iter()
        .map(|s| s.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Whether the session may do what needs `scope` (admin may do everything).
pub fn may(who: &SignedIn, scope: Scope) -> bool {
    who.principal.allows(scope)
}

/// A time from the store (ms since the epoch) as UTC.
pub fn when(ms: i64) -> String {
    gonio_store::utc_text(ms)
}

/// A state as a badge the stylesheet colours.
pub fn state(s: &str) -> Markup {
    html! { span class={"state state-" (s)} { (s) } }
}

/// A button that calls the API: `method url`, with an optional JSON body; the page reloads
/// when it succeeds, and shows the problem's detail when it is refused.
pub fn api_button(label: &str, method: &str, url: &str, body: Option<&str>) -> Markup {
    html! {
        button type="button" data-method=(method) data-url=(url) data-body=[body] { (label) }
    }
}

/// Percent-encodes a query value.
pub fn url_encode(s: &str) -> String {
    form_urlencoded::byte_serialize(s.as_bytes()).collect()
}

/// A JSON value for a `<pre>`, indented.
pub fn pretty(v: &serde_json::Value) -> String {
    serde_json::to_string_pretty(v).unwrap_or_default()
}

/// A number with `digits` decimals, or a dash.
pub fn num(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "-".into(),
    }
}

/// The page of a refused or missing thing: its problem in words.
pub fn problem_page(who: &SignedIn, active: &str, title: &str, detail: &str) -> Markup {
    page(
        title,
        who,
        active,
        html! { p.detail role="alert" { (detail) } },
    )
}

/// Nothing to show yet, said in words.
pub fn empty(what: &str) -> Markup {
    html! { p.empty { (what) } }
}

/// The inline SVG of an empty-state-free bar: done of total.
pub fn progress(done: i64, total: i64) -> Markup {
    let pct = if total > 0 {
        (100.0 * done as f64 / total as f64).clamp(0.0, 100.0)
    } else {
        0.0
    };
    html! {
        progress max=(total.max(1)) value=(done.min(total.max(1))) aria-label="points done" {
            (format!("{pct:.0} %"))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_are_utc() {
        assert_eq!(when(0), "1970-01-01 00:00:00");
        assert_eq!(when(1_797_457_500_000), "2026-12-16 21:45:00");
    }
}

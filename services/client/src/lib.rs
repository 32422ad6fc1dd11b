//! A small HTTP client of the service, for the CLI, the tests and the load generator: JSON calls
//! with the bearer token, and the event stream parsed from `text/event-stream`.

use futures::StreamExt;
use reqwest::StatusCode;
use serde_json::Value;

#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("{0}")]
    Http(#[from] reqwest::Error),
    #[error("{status}: {body}")]
    Refused { status: u16, body: Value },
    #[error("the event stream broke: {0}")]
    Stream(String),
}

#[derive(Debug, Clone)]
pub struct Client {
    http: reqwest::Client,
    base: String,
    token: String,
}

/// One Server-Sent Event.
#[derive(Debug, Clone, PartialEq)]
pub struct SseEvent {
    pub id: Option<i64>,
    pub event: String,
    pub data: Value,
}

impl Client {
    /// A client of `base` (http:// or https://, the public web's roots trusted).
    pub fn new(base: &str, token: &str) -> Client {
        // Without a CA file only the TLS backend's start can fail, and reqwest::Client::new
        // panics on that as well.
        Client::build(base, token, None).expect("the TLS backend starts")
    }

    /// A client that also trusts the CA certificates of a PEM file: a lab's own CA, or the
    /// service's self-signed certificate.
    pub fn with_ca(base: &str, token: &str, ca_pem: &[u8]) -> Result<Client, ClientError> {
        Client::build(base, token, Some(ca_pem))
    }

    fn build(base: &str, token: &str, ca_pem: Option<&[u8]>) -> Result<Client, ClientError> {
        let mut http = reqwest::Client::builder().pool_max_idle_per_host(64);
        if let Some(pem) = ca_pem {
            for cert in reqwest::Certificate::from_pem_bundle(pem)? {
                http = http.add_root_certificate(cert);
            }
        }
        Ok(Client {
            http: http.build()?,
            base: base.trim_end_matches('/').to_string(),
            token: token.to_string(),
        })
    }

    pub fn base(&self) -> &str {
        &self.base
    }

    /// Any call; the status and the JSON body (or the body as a string when it is not JSON).
    pub async fn call(
        &self,
        method: reqwest::Method,
        path: &str,
        body: Option<&Value>,
        headers: &[(&str, &str)],
    ) -> Result<(StatusCode, Value), ClientError> {
        let mut req = self
            .http
            .request(method, format!("{}{path}", self.base))
            .bearer_auth(&self.token);
        for (k, v) in headers {
            req = req.header(*k, *v);
        }
        if let Some(b) = body {
            req = req.json(b);
        }
        let resp = req.send().await?;
        let status = resp.status();
        let text = resp.text().await?;
        let value = serde_json::from_str(&text).unwrap_or(Value::String(text));
        Ok((status, value))
    }

    /// A POST of a body that is not JSON (a scene's TOML), with its content type; the status
    /// and the JSON answer.
    pub async fn post_text(
        &self,
        path: &str,
        content_type: &str,
        body: String,
        headers: &[(&str, &str)],
    ) -> Result<(StatusCode, Value), ClientError> {
        let mut req = self
            .http
            .post(format!("{}{path}", self.base))
            .bearer_auth(&self.token)
            .header(reqwest::header::CONTENT_TYPE, content_type)
            .body(body);
        for (k, v) in headers {
            req = req.header(*k, *v);
        }
        let resp = req.send().await?;
        let status = resp.status();
        let text = resp.text().await?;
        let value = serde_json::from_str(&text).unwrap_or(Value::String(text));
        Ok((status, value))
    }

    /// A call that must succeed (2xx).
    pub async fn ok(
        &self,
        method: reqwest::Method,
        path: &str,
        body: Option<&Value>,
    ) -> Result<Value, ClientError> {
        let (status, value) = self.call(method, path, body, &[]).await?;
        if status.is_success() {
            Ok(value)
        } else {
            Err(ClientError::Refused {
                status: status.as_u16(),
                body: value,
            })
        }
    }

    pub async fn get(&self, path: &str) -> Result<Value, ClientError> {
        self.ok(reqwest::Method::GET, path, None).await
    }

    pub async fn post(&self, path: &str, body: &Value) -> Result<Value, ClientError> {
        self.ok(reqwest::Method::POST, path, Some(body)).await
    }

    /// A GET whose body is kept as bytes, with the status and the headers (files: their ETag
    /// and Content-Digest are checked by the caller).
    pub async fn get_bytes(
        &self,
        path: &str,
    ) -> Result<(StatusCode, reqwest::header::HeaderMap, Vec<u8>), ClientError> {
        let resp = self
            .http
            .get(format!("{}{path}", self.base))
            .bearer_auth(&self.token)
            .send()
            .await?;
        let status = resp.status();
        let headers = resp.headers().clone();
        let bytes = resp.bytes().await?.to_vec();
        Ok((status, headers, bytes))
    }

    pub async fn get_text(&self, path: &str) -> Result<String, ClientError> {
        let resp = self
            .http
            .get(format!("{}{path}", self.base))
            .bearer_auth(&self.token)
            .send()
            .await?;
        let status = resp.status();
        let text = resp.text().await?;
        if status.is_success() {
            Ok(text)
        } else {
            Err(ClientError::Refused {
                status: status.as_u16(),
                body: serde_json::from_str(&text).unwrap_or(Value::String(text)),
            })
        }
    }

    /// The scan's events after `after` (0: all), until the server ends the stream.
    pub async fn events(
        &self,
        scan: i64,
        after: i64,
    ) -> Result<futures::stream::BoxStream<'static, Result<SseEvent, ClientError>>, ClientError>
    {
        let resp = self
            .http
            .get(format!("{}/v1/scans/{scan}/events", self.base))
            .bearer_auth(&self.token)
            .header("Last-Event-ID", after.to_string())
            .send()
            .await?;
        if !resp.status().is_success() {
            let status = resp.status().as_u16();
            let text = resp.text().await.unwrap_or_default();
            return Err(ClientError::Refused {
                status,
                body: serde_json::from_str(&text).unwrap_or(Value::String(text)),
            });
        }
        let bytes = resp.bytes_stream();
        Ok(
            futures::stream::unfold((bytes, String::new()), |(mut bytes, mut buf)| async move {
                loop {
                    if let Some(end) = buf.find("\n\n") {
                        let block: String = buf.drain(..end + 2).collect();
                        match parse_block(&block) {
                            Some(e) => return Some((Ok(e), (bytes, buf))),
                            None => continue, // a keep-alive comment
                        }
                    }
                    match bytes.next().await {
                        Some(Ok(chunk)) => buf.push_str(&String::from_utf8_lossy(&chunk)),
                        Some(Err(e)) => {
                            return Some((Err(ClientError::Stream(e.to_string())), (bytes, buf)));
                        }
                        None => return None,
                    }
                }
            })
            .boxed(),
        )
    }
}

fn parse_block(block: &str) -> Option<SseEvent> {
    let (mut id, mut event, mut data) = (None, String::from("message"), String::new());
    let mut any = false;
    for line in block.lines() {
        if let Some(v) = line.strip_prefix("id:") {
            id = v.trim().parse().ok();
            any = true;
        } else if let Some(v) = line.strip_prefix("event:") {
            event = v.trim().to_string();
            any = true;
        } else if let Some(v) = line.strip_prefix("data:") {
            if !data.is_empty() {
                data.push('\n');
            }
            data.push_str(v.strip_prefix(' ').unwrap_or(v));
            any = true;
        }
    }
    any.then(|| SseEvent {
        id,
        event,
        data: serde_json::from_str(&data).unwrap_or(Value::String(data)),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_event_block_parses_and_a_keep_alive_is_skipped() {
        let e = parse_block("id: 7\nevent: progress\ndata: {\"points_done\":3}\n\n").unwrap();
        assert_eq!(e.id, Some(7));
        assert_eq!(e.event, "progress");
        assert_eq!(e.data["points_done"], 3);
        assert!(parse_block(":\n\n").is_none());
    }
}

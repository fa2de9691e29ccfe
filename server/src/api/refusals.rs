//! The answers an operation can get before its handler runs, from the limits in front of every
//! route ([`crate::limits`]): 503 when a budget of requests in flight is used up, a request
//! outlives the request timeout or the database is away; 429 when the client has too many
//! requests in flight, and on writes (POST, PUT, DELETE) past a token's or client's rate or its
//! failed authentications, all with `Retry-After`; and 408 when a request body stalls. The
//! handlers' annotations describe what the handlers answer; these are added to every operation
//! of the document here, so that the document states every status a client can meet
//! (schemathesis checks it does).

use utoipa::openapi::path::Operation;
use utoipa::openapi::schema::{ObjectBuilder, Type};
use utoipa::openapi::{ContentBuilder, Header, OpenApi, Ref, RefOr, Response, ResponseBuilder};

/// Adds the 503 and the 429 to every operation and the 408 to every operation with a body,
/// where the handler's annotation did not already state them.
pub fn apply(doc: &mut OpenApi) {
    for item in doc.paths.paths.values_mut() {
        let operations = [
            (&mut item.get, false),
            (&mut item.head, false),
            (&mut item.options, false),
            (&mut item.trace, false),
            (&mut item.delete, false),
            (&mut item.put, true),
            (&mut item.post, true),
            (&mut item.patch, true),
        ];
        for (operation, body) in operations {
            if let Some(operation) = operation.as_mut() {
                add(
                    operation,
                    "503",
                    "Overloaded, over the request timeout, or the database is unavailable; \
                     retry after Retry-After seconds",
                    true,
                );
                add(
                    operation,
                    "429",
                    "Too many requests in flight from this address, or (writes) too many \
                     writes from this token or address, or too many failed authentications \
                     from this address; retry after Retry-After seconds",
                    true,
                );
                if body {
                    add(
                        operation,
                        "408",
                        "The request body sent nothing for the body timeout (5 s by default)",
                        false,
                    );
                }
            }
        }
    }
}

fn add(operation: &mut Operation, status: &str, description: &str, retry_after: bool) {
    operation
        .responses
        .responses
        .entry(status.to_owned())
        .or_insert_with(|| RefOr::T(refusal(description, retry_after)));
}

fn refusal(description: &str, with_retry_after: bool) -> Response {
    let seconds = ObjectBuilder::new()
        .schema_type(Type::Integer)
        .minimum(Some(1))
        .build();
    let mut retry_after = Header::new(seconds);
    retry_after.description = Some("Seconds to wait before trying again".to_owned());
    let mut response = ResponseBuilder::new().description(description);
    if with_retry_after {
        response = response.header("Retry-After", retry_after);
    }
    response
        .content(
            "application/json",
            ContentBuilder::new()
                .schema(Some(Ref::from_schema_name("ErrorBody")))
                .build(),
        )
        .build()
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_operation_states_the_limits_answers() {
        let doc = crate::api::openapi();
        let mut operations = 0;
        for (path, item) in &doc.paths.paths {
            for (method, operation, body) in [
                ("GET", &item.get, false),
                ("HEAD", &item.head, false),
                ("DELETE", &item.delete, false),
                ("PUT", &item.put, true),
                ("POST", &item.post, true),
            ] {
                let Some(operation) = operation else { continue };
                operations += 1;
                let statuses = &operation.responses.responses;
                assert!(statuses.contains_key("503"), "{method} {path} lacks 503");
                assert!(statuses.contains_key("429"), "{method} {path} lacks 429");
                assert_eq!(
                    statuses.contains_key("408"),
                    body,
                    "{method} {path}: 408 only where a body is sent"
                );
            }
        }
        assert!(operations >= 14, "{operations} operations");
        let json = doc.to_json().expect("json");
        assert!(json.contains("Retry-After"), "the header is stated");
    }
}

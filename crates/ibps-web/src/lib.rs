//! # ibps-web — teach a robot in the browser, or over HTTP
//!
//! A person (at the page served on `/`) or a robot's own software (through the JSON API under
//! `/api`, described by `/api/openapi.json`) runs the IBPS loop of the paper's section 2.5 with an
//! [`ibps::Learner`]: the server proposes a demonstration, the expert says whether it is better
//! or worse than the best so far (or can't tell), and the learner updates its posterior.
//!
//! - [`router::app`] builds the axum [`Router`](axum::Router) from an [`state::AppState`] (the
//!   store, the sessions, the speculation pool) and a [`config::Config`]; the handlers in [`api`]
//!   see only the state, never the router. Tests drive the router with tower's `oneshot`,
//!   [`serve`] binds it to a socket.
//! - [`store::Store`] is the SQLite archive (WAL, `synchronous = FULL`): a verdict is durably
//!   committed before the next demonstration is computed. On start, every stored session is
//!   rebuilt by replaying its archive with its seed, so after a crash (even `kill -9`) each
//!   session has the identical posterior and shows the identical next demonstration.
//! - Security: each session has its own secret (header [`SESSION_SECRET_HEADER`]); an optional
//!   server token (`Authorization: Bearer ...`) guards every `/api` route but the OpenAPI file,
//!   and is required to bind a non-loopback address ([`Config::check`]); bodies are limited in size.
//! - The choice of the best of several (docs/algorithm.md §11): `GET /api/sessions/{id}/choice?k=K`
//!   shows up to `K` new demonstrations at once, `POST /api/sessions/{id}/choice` names the best
//!   of them and the best so far ([`session::PostedChoice`]).
//!
//! ```
//! # tokio::runtime::Runtime::new().unwrap().block_on(async {
//! use ibps_web::{AppState, Config, app, store::Store};
//! let state = AppState::new(Store::open_in_memory()?, Config::default())?;
//! let router = app(state);
//! # let _ = router;
//! # Ok::<(), ibps_web::AppError>(())
//! # }).unwrap();
//! ```

pub mod api;
pub mod auth;
pub mod choice_json;
pub mod config;
pub mod conn;
pub mod error;
pub mod fault;
pub mod limits;
pub mod lock;
pub mod pool;
pub mod pool_api;
pub mod registry;
pub mod render;
pub mod router;
pub mod session;
pub mod speculate;
pub mod state;
pub mod store;
pub mod world;

pub use auth::{SESSION_SECRET_HEADER, constant_time_eq, random_hex};
pub use config::Config;
pub use error::{AppError, AppResult};
pub use router::{OPENAPI, PAGE, app, bind, serve};
pub use state::{AppState, SessionGuard};

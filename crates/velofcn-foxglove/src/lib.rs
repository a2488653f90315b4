//! Pipeline frames as Foxglove messages.

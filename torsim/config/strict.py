"""The rule of every input model (vehicle, layout, scenario, [strength], campaign): unknown keys
refused, strict types, finite numbers only."""

from pydantic import BaseModel, ConfigDict


class Strict(BaseModel):
    """A pydantic model that refuses unknown keys, coerces no types and takes finite numbers
    only; assignments are validated as well."""

    model_config = ConfigDict(
        extra="forbid", validate_assignment=True, strict=True, allow_inf_nan=False
    )

/* The structs' layout as this compiler made it, for archimede_sim.layout.check: the Python binding is
 * compared with it field by field (name, offset, size) whenever a library is loaded. */
#include "runtime.h"

typedef struct {
    const char *name;
    long offset, size;
} am_field;

#define AM_FIELD(S, f) {#f, (long)offsetof(S, f), (long)sizeof(((S *)0)->f)},
static const am_field SIM_FIELDS[] = {AM_SIM_FIELDS(AM_FIELD)};
static const am_field MOTORS_FIELDS[] = {AM_MOTORS_FIELDS(AM_FIELD)};
static const am_field SOLVER_FIELDS[] = {AM_SOLVER_FIELDS(AM_FIELD)};
#undef AM_FIELD

#define AM_STRUCT(S, table) {#S, table, (int)(sizeof table / sizeof table[0]), (long)sizeof(S)}
static const struct {
    const char *name;
    const am_field *fields;
    int count;
    long size;
} STRUCTS[] = {AM_STRUCT(am_sim, SIM_FIELDS), AM_STRUCT(am_motors, MOTORS_FIELDS),
               AM_STRUCT(am_solver, SOLVER_FIELDS)};
#undef AM_STRUCT

static int struct_index(const char *name)
{
    for (int i = 0; i < (int)(sizeof STRUCTS / sizeof STRUCTS[0]); i++)
        if (strcmp(STRUCTS[i].name, name) == 0) return i;
    return -1;
}

/* Field i of the struct named `which`: its name, with its offset and size written out; NULL past the
 * last field or for an unknown struct. */
const char *am_field_layout(const char *which, int i, long *offset, long *size)
{
    int k = struct_index(which);
    if (k < 0 || i < 0 || i >= STRUCTS[k].count) return NULL;
    *offset = STRUCTS[k].fields[i].offset;
    *size = STRUCTS[k].fields[i].size;
    return STRUCTS[k].fields[i].name;
}

/* sizeof the struct named `which`; -1 for an unknown one. */
long am_struct_size(const char *which)
{
    int k = struct_index(which);
    return k < 0 ? -1 : STRUCTS[k].size;
}
